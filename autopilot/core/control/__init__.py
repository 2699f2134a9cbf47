"""How thrust is computed (pure): the paper's model and constrained MPC, its observer, the
drag-aware formulation, the thrust limits and eq. (3). Frame: z positive down, θ positive
nose-up, thrust positive pushing the vehicle down; (front, rear) thrusters."""
