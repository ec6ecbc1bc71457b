kind: serial
workers: null
address: null
