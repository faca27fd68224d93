import sys
from pathlib import Path

# tests/naive.py holds the slow reference implementations.
sys.path.insert(0, str(Path(__file__).parent))
