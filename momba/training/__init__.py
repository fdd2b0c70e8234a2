"""Training: the loop, checkpoints and the run-folder format."""

from momba.training.loop import TrainResult, load_agent, resume, train

__all__ = ["TrainResult", "load_agent", "resume", "train"]
