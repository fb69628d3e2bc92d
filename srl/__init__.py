"""srl: semi-supervised reward learning for offline RL from pixels, built on TorchRL."""

__version__ = "0.1.0"
