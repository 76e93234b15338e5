"""imumocap.sensors.protocols: pure wire codecs (bytes in, validated (w, x, y, z) records out).

``yost2``: Yost Labs 3-Space Gen-2 binary (command builders, response headers, streamed
packets). ``line``: the ``$Q`` checksummed line, plain CSV, i2cdevlib and BNO055 text. No I/O and
no threads here; every parser's ``feed(bytes)`` returns the completed records and never raises on
bad input.
"""
