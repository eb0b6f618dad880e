"""The chair simulated without ROS: the scenario composed (:mod:`.scenario`), the offline loop
(:mod:`.offline`), the run metrics (:mod:`.metrics`) and many runs at once (:mod:`.batch`)."""
