"""The physics (pure core).

Drivetrain, springs, design equations (1)-(18) and (32), drive cycles, and the rig and sedan
plants.
"""
