from sb3_tocla.common.policies import OnlineActorCriticPolicy

MlpPolicy = OnlineActorCriticPolicy

__all__ = ["MlpPolicy"]
