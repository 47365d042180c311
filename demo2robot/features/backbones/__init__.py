"""2D feature extractors behind one interface; `make_backbone` picks one by name."""

from demo2robot.features.backbones.base import Backbone, FeatureMaps, backbone_names, make_backbone

__all__ = ["Backbone", "FeatureMaps", "backbone_names", "make_backbone"]
