"""The decisions and their timing (pure core).

The mode policy, deadlines, staleness, lock-step pairing and real-time scheduling.
"""
