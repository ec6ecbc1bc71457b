def main():
    print("morphoplast")
