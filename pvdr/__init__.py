"""pvdr: the command line that composes the controller service (``api``) and the plant simulator
(``plant_sim``) at the edge. The packages below it never import this one."""
