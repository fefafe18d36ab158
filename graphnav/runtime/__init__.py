"""One run of an estimator on a sample stream: the closed loop (:mod:`.closed_loop`) and
the replay of a run log (:mod:`.replay`) on one shared core (:mod:`.session`); the
inputs' guards (:mod:`.feed`, :mod:`.delivery`, :mod:`.vision_gate`, :mod:`.frame_guard`,
:mod:`.safety`) and the run folder's outputs (:mod:`.output`, :mod:`.metrics`,
:mod:`.path_metrics`). Design: docs/design/runtime.md."""

__all__: list[str] = []
