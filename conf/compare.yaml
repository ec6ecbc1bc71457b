# morphoplast compare experiment=NAME
experiment: ???
tracking_uri: sqlite:///mlflow.db
out: null        # default outputs/compare/<experiment>
level: 0.75      # fitness level for "generations to reach"
