"""Speed against accuracy, and where each method fails.

calibrate  single impacts of every material pair, every engine, head-on to grazing, against Walton's model
stability  runs that push each engine past its limits and record which failure detection fired
accuracy   cost (wall s per unit t-dagger) against profile accuracy on the periodic window, Pareto front
scale      cost against number of spheres, and the full track on 1 and 2 MPI ranks
scene      model no more than a scene needs: the periodic window against the full track
"""
