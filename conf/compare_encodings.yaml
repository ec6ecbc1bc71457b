# morphoplast compare_encodings experiments=[cartpole_10x10,cartpole_neat,cartpole_hyperneat,cartpole_direct]
# Campaigns of different encodings side by side (one MLflow experiment each).
experiments: ???
tracking_uri: sqlite:///mlflow.db
out: null        # default outputs/compare/encodings
level: 0.75      # fitness level for "evaluations / generations to reach"
