"""Estimator back-ends behind one protocol: the registry, the EKF adapter and its
extensions, the baselines, and the GTSAM smoother (:mod:`graphnav.estimators.smoother`)."""
