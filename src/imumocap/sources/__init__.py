"""Sample sources built on the lower layers: the built-in demo performer (real motion through the
sensor error model) and the replay of recordings.

They sit above ``sensors`` (which they feed through its LatestSampleBuffer) and use the motion,
evaluation and recording layers, so they live here rather than in ``sensors``, whose imports
point only down (geometry, errors). Every source offers ``buffer``, ``start()``, ``stop()``,
``status()`` (the :class:`~imumocap.sensors.source.SampleSource` protocol) and ``pump(now_s)``.
"""
