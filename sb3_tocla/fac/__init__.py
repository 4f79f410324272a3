from sb3_tocla.fac.fac import FAC
from sb3_tocla.fac.policies import MlpPolicy

__all__ = ["FAC", "MlpPolicy"]
