from sb3_tocla.tocla.policies import MlpPolicy
from sb3_tocla.tocla.tocla import TOCLA

__all__ = ["TOCLA", "MlpPolicy"]
