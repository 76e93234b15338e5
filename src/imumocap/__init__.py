"""imumocap: ten wearable IMUs to a live, walking 3-D avatar (Arsenault and Whitehead's system)."""

__version__ = "0.1.0"
