# Random pad-first grasps: the data collection of §6.1.1-6.1.2 (a pad steered to a random
# surface point, then Close Fingers).
strategy: random
tries: 3            # grasps retried until an active pad reports contact
