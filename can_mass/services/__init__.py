"""The processes: simulator, estimator daemon, gateway, replay and the demo."""
