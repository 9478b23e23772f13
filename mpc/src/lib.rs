//! Planners over a batched model and a batched reward; knows neither environments nor networks.
//! Owns: the `BatchDynamics`/`BatchReward`/`Planner` traits, random shooting, CEM, MPPI, QP
//! refinement and command filtering.
