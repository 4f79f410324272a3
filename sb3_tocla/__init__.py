"""Online actor-critic algorithms for Stable-Baselines3: AC, CACLA, FAC and TOCLA (the TOCLA paper) and StreamAC."""

from sb3_tocla.ac import AC
from sb3_tocla.cacla import CACLA
from sb3_tocla.common.live import SpacesEnv
from sb3_tocla.common.obgd import ObGD
from sb3_tocla.common.online import DivergenceError
from sb3_tocla.fac import FAC
from sb3_tocla.stream_ac import StreamAC
from sb3_tocla.tocla import TOCLA
from sb3_tocla.version import __version__

__all__ = ["AC", "CACLA", "FAC", "TOCLA", "DivergenceError", "ObGD", "SpacesEnv", "StreamAC", "__version__"]
