import os
import sys

# Tests import the helpers module next to them (tests/independent.py).
sys.path.insert(0, os.path.dirname(__file__))
