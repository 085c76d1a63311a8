"""Learning: recordings of sensor/actuator data, the paper's genetic training, the experiment
of Figure 4 and its plots.
"""
