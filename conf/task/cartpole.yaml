name: cartpole
size_x: 10
size_y: 10
pool_start_seed: 3000000
