"""The sensor pipeline: simulator state -> the measurement the controller may use now.

    feature source (oracle projection, or render + detect)   oracle_source, rendered_source
      (a camera that is not ideal: frame formation over     camera_source, camera/,
      the exposure and readout, its lens and noise)          camera_config
      -> drops and noise                                     corruption
      -> wrapping stages (e.g. scripted faults)              stage, pipeline
      -> latency buffer                                      latency_buffer
    render-ahead: a stage that renders step k's frame on the GL thread while step k
    computes, and measures it at step k + 1                  render_ahead
    a camera at its own frame rate: which frame a step uses  frame_clock

Every stage passes a :class:`~ibvs_sim.vision.result.TagDetection`; randomness comes
only from the generator passed in, drawn in the same order whatever the stages.
"""
