"""(package notes: written in phase 2)"""
