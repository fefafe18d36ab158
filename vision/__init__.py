"""Vision front-end: ceiling features -> discrete/continuous homography -> VisionSample.

Modules (leaf package: numpy, scipy, cv2 and graphnav.core only; docs/design/vision.md):

* ``homography``  discrete homography (3), (4): robust fit, decomposition.
* ``continuous``  continuous homography (5): velocity from optical flow.
* ``chain``       camera -> robot frame and pose chaining (17).
* ``depth``       depth measurement (18), (20).
* ``tracker``     Shi-Tomasi corners in the ROIs of Fig. 4, pyramidal KLT.
* ``undistort``   the calibrated lens on the front-end side.
* ``revisit``     loop closures against older anchors (an addition to the paper).
* ``params``      the [vision] config section.
* ``frontend``    :class:`vision.frontend.Frontend`: CameraFrame -> VisionSample.
"""
