from sb3_tocla.stream_ac.policies import MlpPolicy
from sb3_tocla.stream_ac.stream_ac import StreamAC

__all__ = ["MlpPolicy", "StreamAC"]
