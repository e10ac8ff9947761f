"""Write the example designs to examples/*.json (rerun after changing designer/examples.py)."""

from designer.examples import write_examples

if __name__ == "__main__":
    for p in write_examples():
        print(p)
