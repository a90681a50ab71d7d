"""Speed against accuracy, and where each method fails (issue 9).

calibrate  single impacts of every material pair, every engine, head-on to grazing, against Walton's model
stability  runs that push each engine past its limits and record which failure detection fired
accuracy   cost (wall s per unit t-dagger) against profile accuracy on the periodic window, Pareto front
"""
