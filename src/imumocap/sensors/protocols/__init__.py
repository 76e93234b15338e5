"""imumocap.sensors.protocols: pure wire codecs (bytes in, validated (w, x, y, z) records out).

``yost2``: Yost Labs 3-Space Gen-2 binary (big-endian; command builders, response headers,
streamed packets, dongle logical ids). ``yost3``: 3-Space Gen-3 (little-endian binary commands,
the ASCII settings protocol, streamed batches); both build their response headers on
``_header.BitfieldHeaderLayout``. ``line``: the ``$Q`` checksummed line, plain CSV,
i2cdevlib and BNO055 text. ``teapot``: the MPU6050 DMP 14-byte teapot packet. No I/O and no
threads here; every parser's ``feed(bytes)`` returns the completed records and never raises on
bad input.
"""
