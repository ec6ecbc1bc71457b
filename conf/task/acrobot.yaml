name: acrobot
size_x: 20
size_y: 20
pool_start_seed: 5000000
