# Open-loop replay of the training datasets in the twin (movgrasp.replay): the data's ceiling.
datasets: [proposed, conventional]   # <paths.datasets>/<name>.npz
seed_base: 300000                    # fresh trial seeds (apart from teaching 0+, Table I 100000+, validation 200000+)
limit: null                          # replay only each dataset's first N sequences; null = all
