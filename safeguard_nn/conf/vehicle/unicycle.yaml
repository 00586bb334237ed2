# Unicycle kinematics (eq. 1): constant speed over ground, the course is the input.
name: unicycle
