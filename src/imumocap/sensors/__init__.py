"""imumocap.sensors: from sensor bytes to the latest-sample buffer.

Layers: ``protocols/`` (pure byte parsers and command builders) -> ``transports`` (ports by
pyserial URL) -> ``reader`` (one thread per port) -> ``buffer`` (lock-free latest samples) ->
``source`` (what the app starts and stops). ``simulators`` and the ``yostsim://`` URL scheme
stand in for hardware.
"""
