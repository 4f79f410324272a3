from sb3_tocla.ac.ac import AC
from sb3_tocla.ac.policies import MlpPolicy

__all__ = ["AC", "MlpPolicy"]
