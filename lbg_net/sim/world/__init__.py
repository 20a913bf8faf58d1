"""Simulated worlds: obstacle worlds with the ultrasonic sensor, the robot body, the wheel/pedal and stylus plants."""
