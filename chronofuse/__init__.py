"""ChronoFuse: availability-time event-based object detection (formats, representations, models, training,
streaming evaluation, baselines and dataset loaders). The lower layer: it never imports `simbench`."""

__version__ = "0.1.0"
