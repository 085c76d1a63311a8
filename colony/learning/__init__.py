"""Learning: recordings of sensor/actuator data, the paper's genetic training, fitness evolution and
the compiled population evaluation it runs on.
"""
