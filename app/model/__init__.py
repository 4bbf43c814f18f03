"""The app's Qt-free part: the session model, edits, events, pointer logic, the live solve."""
