# Widest-unexplored-cone coarse exploration with Close Fingers fine exploration (§4.1.3).
strategy: cone
tries: 3
