"""Component-form 3-vectors and unit quaternions, Euler angles, the smooth surrogates (square root,
fractional power, switching) the laws use, and the power, sine, cosine and atan2 that XLA:CPU
vectorises in float32.
"""
