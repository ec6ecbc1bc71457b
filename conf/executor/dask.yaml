kind: dask
workers: null      # LocalCluster size when no address is given
address: null      # e.g. tcp://scheduler-host:8786 to use a running cluster
