"""Evaluate a policy on N seeded episodes of a registered unicycle id (the command line of
`unicycle.learn.evaluate`, whose docstring lists the policies and the numbers printed).

    python examples/evaluate.py examples/policies/ride_v1_dagger.zip --env unicycle/Ride-v1
    python examples/evaluate.py ride-lqr --env unicycle/Ride-v1 --episodes 100
    python examples/evaluate.py pattern2 --env unicycle/Balance-v1
"""

from unicycle.learn.evaluate import main

if __name__ == "__main__":
    main()
