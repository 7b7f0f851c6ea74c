"""The true vehicle: its parameters and limits, rigid-body dynamics, rotors, and what the controller
does not know (truth models, disturbances, sensor errors).
"""
