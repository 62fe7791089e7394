# Open-loop replay of the training datasets in the twin (movgrasp.replay): the data's ceiling.
datasets: [proposed, conventional]   # <paths.datasets>/<name>.npz
seed_base: 200000                    # fresh trial seeds (apart from Table I's 100000+ and teaching's 0+)
limit: null                          # replay only each dataset's first N sequences; null = all
