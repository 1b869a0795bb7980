"""The sensor pipeline: simulator state -> the measurement the controller may use now.

    feature source (oracle projection, or render + detect)   oracle_source, rendered_source
      -> drops and noise                                     corruption
      -> wrapping stages (e.g. scripted faults)              stage, pipeline
      -> latency buffer                                      latency_buffer
    render-ahead: a stage that renders step k's frame on the GL thread while step k
    computes, and measures it at step k + 1                  render_ahead

Every stage passes a :class:`~ibvs_sim.vision.result.TagDetection`; randomness comes
only from the generator passed in, drawn in the same order whatever the stages.
"""
