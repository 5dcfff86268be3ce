"""Many users: one hover point for all (exact intersection of serving discs, altitude
search), several users in turn (a travelling-salesman problem with neighbourhoods), and
a fleet of UAVs (assignment, tours, separation in time)."""

from .discs import discs_intersect, nearest_point_of_discs
from .fleet import FleetPlan, plan_fleet
from .serve import HoverChoice, ServeProblem, TourPlan, UserService, common_hover_point, plan_tour
from .tour import TourProblem, TourResult, solve_tour
from .users import GroundUser, UserRecord, read_users, users_from_records

__all__ = [
    "discs_intersect", "nearest_point_of_discs", "FleetPlan", "plan_fleet", "HoverChoice", "ServeProblem", "TourPlan",
    "UserService", "common_hover_point", "plan_tour", "TourProblem", "TourResult", "solve_tour", "GroundUser",
    "UserRecord", "read_users", "users_from_records",
]
