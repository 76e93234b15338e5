"""imumocap.eval: the sensor error model, accuracy metrics and the headless pipeline.

- :mod:`imumocap.eval.simulate`: :class:`~imumocap.eval.simulate.ErrorModel` and
  :func:`~imumocap.eval.simulate.simulate`, a ground-truth motion to the ten streams a suit
  would report, calibration poses first;
- :mod:`imumocap.eval.metrics`: orientation, position, drift, foot-slide, jitter, game metrics;
- :mod:`imumocap.eval.pipeline`: recording to calibrated, solved poses (``solve_stream``), BVH and
  pose CSV (``export_files``), scores against truth (``evaluate``) and the error plot.

Submodules are imported on use (``from imumocap.eval import pipeline``), so importing the
package stays cheap.
"""
