from sb3_tocla.cacla.cacla import CACLA
from sb3_tocla.cacla.policies import MlpPolicy

__all__ = ["CACLA", "MlpPolicy"]
