"""The exact, independent plan validator (FORMATS.md, "What a valid plan is"): every rule
recomputed from the scenario and the solution's rows, nothing taken from the planner."""

from dtapp.check.report import RULES, ConflictChecker, Rule, ValidationReport, Violation
from dtapp.check.validator import validate

__all__ = ["RULES", "ConflictChecker", "Rule", "ValidationReport", "Violation", "validate"]
