-- Schema version 4: the Hessians of an edge's descents (the stiff integrator's, one per
-- factorisation, and the Newton polish's), beside their force evaluations. NULL for edges stored
-- before this column existed.
ALTER TABLE edges ADD COLUMN descent_hessian_evals INTEGER;
