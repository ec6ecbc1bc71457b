kind: processes
workers: null      # null: one per core
address: null
